<?xml version="1.0" encoding="UTF-8"?>
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="d1a" from="u0" to="u1" priority="10" numLanes="3" speed="36.11" spreadType="right">
        <lane index="0" width="3.75" speed="36.11"/>
        <lane index="1" width="3.75" speed="36.11"/>
        <lane index="2" width="3.75" speed="36.11"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="0.00"/>
        <param key="dncimm.laneOffset" value="0"/>
    </edge>
    <edge id="d1b" from="u1" to="u2" priority="10" numLanes="3" speed="25.00" spreadType="right">
        <lane index="0" width="3.75" speed="25.00"/>
        <lane index="1" width="3.75" speed="25.00"/>
        <lane index="2" width="3.75" speed="25.00"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="2070.00"/>
        <param key="dncimm.laneOffset" value="0"/>
    </edge>
    <edge id="d1c" from="u2" to="u3" priority="10" numLanes="2" speed="25.00" spreadType="right">
        <lane index="0" width="3.75" speed="25.00"/>
        <lane index="1" width="3.75" speed="25.00"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.s0" value="2170.00"/>
        <param key="dncimm.laneOffset" value="1"/>
    </edge>
    <edge id="d2a" from="l0" to="l1" priority="10" numLanes="3" speed="36.11" spreadType="right">
        <lane index="0" width="3.75" speed="36.11"/>
        <lane index="1" width="3.75" speed="36.11"/>
        <lane index="2" width="3.75" speed="36.11"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.s0" value="0.00"/>
        <param key="dncimm.laneOffset" value="0"/>
    </edge>
    <edge id="d2b" from="l1" to="l2" priority="10" numLanes="3" speed="25.00" spreadType="right">
        <lane index="0" width="3.75" speed="25.00"/>
        <lane index="1" width="3.75" speed="25.00"/>
        <lane index="2" width="3.75" speed="25.00"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.s0" value="2070.00"/>
        <param key="dncimm.laneOffset" value="0"/>
    </edge>
    <edge id="d2c" from="l2" to="l3" priority="10" numLanes="2" speed="25.00" spreadType="right">
        <lane index="0" width="3.75" speed="25.00"/>
        <lane index="1" width="3.75" speed="25.00"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.s0" value="2170.00"/>
        <param key="dncimm.laneOffset" value="1"/>
    </edge>
</edges>
