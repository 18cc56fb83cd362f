<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="u0" x="2020.00" y="-24.50" type="priority"/>
    <node id="u1" x="414.00" y="-24.50" type="priority"/>
    <node id="u2" x="180.00" y="-24.50" type="priority"/>
    <node id="u3" x="-300.00" y="-24.50" type="priority"/>
    <node id="l0" x="-1600.00" y="-29.33" type="priority"/>
    <node id="l1" x="720.00" y="-29.33" type="priority"/>
    <node id="r1s" x="814.00" y="-13.25" type="priority"/>
</nodes>
