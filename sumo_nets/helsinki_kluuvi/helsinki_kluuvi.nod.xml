<?xml version='1.0' encoding='UTF-8'?>
<nodes>
  <!-- helsinki_kluuvi: imported from OpenStreetMap, scaled by 0.1 (see network.yaml) -->
  <node id="1369465861" x="19.7610" y="30.9170" type="priority" />
  <node id="1369465868" x="28.8710" y="31.1780" type="priority" />
  <node id="1369465882" x="11.0460" y="33.3060" type="dead_end" />
  <node id="1413816272" x="0.0000" y="21.1980" type="dead_end" />
  <node id="2306280123" x="19.6330" y="36.6640" type="dead_end" />
  <node id="264008537" x="29.3560" y="0.3250" type="dead_end" />
  <node id="288554596" x="35.4330" y="11.7790" type="dead_end" />
  <node id="288883181" x="29.2760" y="10.3490" type="priority" />
  <node id="289550530" x="28.9630" y="26.3360" type="priority" />
  <node id="293388250" x="28.1520" y="31.1680" type="priority" />
  <node id="297100377" x="29.6000" y="31.2060" type="priority" />
  <node id="3127563602" x="23.4940" y="31.0400" type="priority" />
  <node id="324694810" x="32.0960" y="31.2680" type="priority" />
  <node id="324703056" x="19.7490" y="31.5520" type="priority" />
  <node id="3356351950" x="35.7370" y="20.1820" type="dead_end" />
  <node id="343813967" x="42.9510" y="31.5480" type="dead_end" />
  <node id="376008286" x="29.8080" y="16.1400" type="right_before_left" />
  <node id="426911765" x="20.4060" y="0.0000" type="dead_end" />
  <node id="4435014117" x="28.2150" y="56.7510" type="dead_end" />
  <node id="4435014125" x="29.5470" y="11.7970" type="right_before_left" />
  <node id="4435014126" x="29.7400" y="18.0380" type="right_before_left" />
  <node id="4435014128" x="11.0650" y="21.3660" type="right_before_left" />
  <node id="4435014132" x="19.9910" y="21.5660" type="priority" />
  <node id="cluster_25469824_4435014129_4435014130" x="29.1800" y="20.9260" type="priority" />
</nodes>