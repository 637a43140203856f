<?xml version="1.0" encoding="UTF-8"?>
<nodes>
    <node id="A" x="-20.0" y="0.0" type="dead_end"/>
    <node id="B" x="20.0" y="0.0" type="dead_end"/>
</nodes>
