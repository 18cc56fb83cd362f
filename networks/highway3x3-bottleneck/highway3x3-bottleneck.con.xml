<?xml version="1.0" encoding="UTF-8"?>
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="d1a" to="d1b" fromLane="0" toLane="0"/>
    <connection from="d1a" to="d1b" fromLane="1" toLane="1"/>
    <connection from="d1a" to="d1b" fromLane="2" toLane="2"/>
    <connection from="d1b" to="d1c" fromLane="1" toLane="0"/>
    <connection from="d1b" to="d1c" fromLane="2" toLane="1"/>
    <connection from="d1b" to="d1c" fromLane="0" toLane="0"/>
    <connection from="d2a" to="d2b" fromLane="0" toLane="0"/>
    <connection from="d2a" to="d2b" fromLane="1" toLane="1"/>
    <connection from="d2a" to="d2b" fromLane="2" toLane="2"/>
    <connection from="d2b" to="d2c" fromLane="1" toLane="0"/>
    <connection from="d2b" to="d2c" fromLane="2" toLane="1"/>
    <connection from="d2b" to="d2c" fromLane="0" toLane="0"/>
</connections>
