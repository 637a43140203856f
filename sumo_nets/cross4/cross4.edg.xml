<?xml version="1.0" encoding="UTF-8"?>
<!-- One 0.35 m lane per direction; the north-south road (priority 2) has right of way. -->
<edges>
    <edge id="N2C" from="N" to="C" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2N" from="C" to="N" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="S2C" from="S" to="C" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2S" from="C" to="S" priority="2" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="E2C" from="E" to="C" priority="1" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2E" from="C" to="E" priority="1" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="W2C" from="W" to="C" priority="1" numLanes="1" speed="10.0" width="0.35"/>
    <edge id="C2W" from="C" to="W" priority="1" numLanes="1" speed="10.0" width="0.35"/>
</edges>
