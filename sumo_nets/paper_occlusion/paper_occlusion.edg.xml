<?xml version="1.0" encoding="UTF-8"?>
<!-- One 0.35 m lane each, centred on the road axis (spreadType center): northbound S->N (priority 2)
     and eastbound W->E (priority 1). -->
<edges>
    <edge id="S2C" from="S" to="C" priority="2" numLanes="1" speed="10.0" width="0.35" spreadType="center"/>
    <edge id="C2N" from="C" to="N" priority="2" numLanes="1" speed="10.0" width="0.35" spreadType="center"/>
    <edge id="W2C" from="W" to="C" priority="1" numLanes="1" speed="10.0" width="0.35" spreadType="center"/>
    <edge id="C2E" from="C" to="E" priority="1" numLanes="1" speed="10.0" width="0.35" spreadType="center"/>
</edges>
