<?xml version="1.0" encoding="UTF-8"?>
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="d1a" to="d1b" fromLane="0" toLane="1"/>
    <connection from="d1a" to="d1b" fromLane="1" toLane="2"/>
    <connection from="d1a" to="d1b" fromLane="2" toLane="3"/>
    <connection from="d1b" to="d1c" fromLane="1" toLane="0"/>
    <connection from="d1b" to="d1c" fromLane="2" toLane="1"/>
    <connection from="d1b" to="d1c" fromLane="3" toLane="2"/>
    <connection from="r1" to="d1b" fromLane="0" toLane="0"/>
</connections>
