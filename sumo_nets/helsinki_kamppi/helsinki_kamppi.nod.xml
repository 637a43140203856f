<?xml version='1.0' encoding='UTF-8'?>
<nodes>
  <!-- helsinki_kamppi: imported from OpenStreetMap, scaled by 0.1 (see network.yaml) -->
  <node id="1377211669" x="4.8110" y="13.9510" type="priority" />
  <node id="1380411607" x="35.7170" y="0.0000" type="dead_end" />
  <node id="1380411608" x="35.6690" y="2.7140" type="right_before_left" />
  <node id="1456572633" x="20.4270" y="21.1940" type="priority" />
  <node id="1621482165" x="39.7670" y="14.8750" type="dead_end" />
  <node id="2218810056" x="12.1050" y="18.7130" type="priority" />
  <node id="2264808902" x="6.1670" y="30.8110" type="priority" />
  <node id="2264808905" x="3.3450" y="34.7320" type="dead_end" />
  <node id="2394117042" x="22.1190" y="7.1740" type="priority" />
  <node id="2403899237" x="23.0170" y="2.0290" type="dead_end" />
  <node id="2524250200" x="24.7970" y="4.2690" type="priority" />
  <node id="25291564" x="12.3930" y="2.3610" type="dead_end" />
  <node id="25291581" x="24.7520" y="5.5650" type="priority" />
  <node id="25292451" x="35.4610" y="14.6340" type="priority" />
  <node id="25345666" x="35.1670" y="21.4450" type="priority" />
  <node id="256257151" x="4.1620" y="37.3080" type="dead_end" />
  <node id="292727238" x="24.8120" y="10.2390" type="priority" />
  <node id="296250765" x="13.2060" y="2.8890" type="dead_end" />
  <node id="314936319" x="20.0320" y="14.3500" type="priority" />
  <node id="317703799" x="31.1010" y="14.2910" type="priority" />
  <node id="319525590" x="7.5190" y="28.8110" type="priority" />
  <node id="319784143" x="18.3610" y="13.3070" type="priority" />
  <node id="401354505" x="9.3590" y="29.6770" type="priority" />
  <node id="449182529" x="12.6550" y="24.7640" type="priority" />
  <node id="775994754" x="2.3580" y="12.3680" type="dead_end" />
  <node id="775997502" x="0.0000" y="21.5140" type="dead_end" />
  <node id="779189653" x="36.8420" y="2.7530" type="dead_end" />
  <node id="900509766" x="38.7790" y="21.5170" type="dead_end" />
  <node id="913250152" x="24.9340" y="0.2860" type="dead_end" />
  <node id="cluster_1372470119_317703803_317703805" x="14.9730" y="20.1080" type="right_before_left" />
  <node id="cluster_1372477605_246630384_246630386_266378250_#6more" x="21.2410" y="9.4240" type="priority" />
</nodes>