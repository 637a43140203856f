<?xml version="1.0" encoding="UTF-8"?>
<!-- East-west main road (priority 2), minor road from the south (priority 1). -->
<edges>
    <edge id="S2C" from="S" to="C" priority="1" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2S" from="C" to="S" priority="1" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="E2C" from="E" to="C" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2E" from="C" to="E" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="W2C" from="W" to="C" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2W" from="C" to="W" priority="2" numLanes="1" speed="10.0" width="0.35"/>
</edges>
