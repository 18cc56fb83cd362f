<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="u0" x="2020.00" y="-21.25" type="priority"/>
    <node id="u1" x="-300.00" y="-21.25" type="priority"/>
    <node id="l0" x="-1600.00" y="-26.20" type="priority"/>
    <node id="l1" x="720.00" y="-26.20" type="priority"/>
</nodes>
