<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="u0" x="2020.00" y="-21.25" type="priority"/>
    <node id="u1" x="-50.00" y="-21.25" type="priority"/>
    <node id="u2" x="-150.00" y="-21.25" type="zipper"/>
    <node id="u3" x="-450.00" y="-21.25" type="priority"/>
    <node id="l0" x="-1600.00" y="-25.25" type="priority"/>
    <node id="l1" x="470.00" y="-25.25" type="priority"/>
    <node id="l2" x="570.00" y="-25.25" type="zipper"/>
    <node id="l3" x="870.00" y="-25.25" type="priority"/>
</nodes>
