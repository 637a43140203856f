<?xml version="1.0" encoding="UTF-8"?>
<edges>
    <edge id="A2B" from="A" to="B" priority="1" numLanes="2" speed="10.0" width="0.35"/>
</edges>
