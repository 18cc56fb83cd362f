<?xml version="1.0" encoding="UTF-8"?>
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="d1a" from="u0" to="u1" priority="10" numLanes="3" speed="35.00" spreadType="right">
        <lane index="0" width="3.75" speed="35.00"/>
        <lane index="1" width="3.75" speed="35.00"/>
        <lane index="2" width="3.75" speed="35.00"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="0.00"/>
        <param key="dncimm.laneOffset" value="1"/>
    </edge>
    <edge id="d1b" from="u1" to="u2" priority="10" numLanes="4" speed="35.00" spreadType="right">
        <lane index="0" width="3.25" speed="35.00"/>
        <lane index="1" width="3.75" speed="35.00"/>
        <lane index="2" width="3.75" speed="35.00"/>
        <lane index="3" width="3.75" speed="35.00"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="1606.00"/>
        <param key="dncimm.laneOffset" value="0"/>
    </edge>
    <edge id="d1c" from="u2" to="u3" priority="10" numLanes="3" speed="35.00" spreadType="right">
        <lane index="0" width="3.75" speed="35.00"/>
        <lane index="1" width="3.75" speed="35.00"/>
        <lane index="2" width="3.75" speed="35.00"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="1840.00"/>
        <param key="dncimm.laneOffset" value="1"/>
    </edge>
    <edge id="d2" from="l0" to="l1" priority="10" numLanes="3" speed="35.00" spreadType="right">
        <lane index="0" width="3.75" speed="35.00"/>
        <lane index="1" width="3.75" speed="35.00"/>
        <lane index="2" width="3.75" speed="35.00"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.s0" value="0.00"/>
        <param key="dncimm.laneOffset" value="0"/>
    </edge>
    <edge id="r1" from="r1s" to="u1" priority="10" numLanes="1" speed="27.78" spreadType="right" shape="814.00,-13.25 414.00,-13.25" length="400.00">
        <lane index="0" width="3.25" speed="27.78"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="1206.00"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.ramp" value="1"/>
    </edge>
</edges>
