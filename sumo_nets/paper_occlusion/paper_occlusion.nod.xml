<?xml version="1.0" encoding="UTF-8"?>
<!-- paper_occlusion: two one-way roads crossing at right angles, QCar scale (metres). -->
<nodes>
    <node id="C" x="0.0" y="0.0" type="priority"/>
    <node id="S" x="0.0" y="-15.0" type="dead_end"/>
    <node id="N" x="0.0" y="15.0" type="dead_end"/>
    <node id="W" x="-15.0" y="0.0" type="dead_end"/>
    <node id="E" x="15.0" y="0.0" type="dead_end"/>
</nodes>
