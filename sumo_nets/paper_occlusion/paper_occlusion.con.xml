<?xml version="1.0" encoding="UTF-8"?>
<!-- Straight through only: no turns, so the two paths cross once, at the junction centre. -->
<connections>
    <connection from="S2C" to="C2N" fromLane="0" toLane="0"/>
    <connection from="W2C" to="C2E" fromLane="0" toLane="0"/>
</connections>
