<?xml version="1.0" encoding="UTF-8"?>
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="d1" from="u0" to="u1" priority="10" numLanes="3" speed="39.00" spreadType="right">
        <lane index="0" width="3.75" speed="39.00"/>
        <lane index="1" width="3.75" speed="39.00"/>
        <lane index="2" width="3.75" speed="39.00"/>
    </edge>
    <edge id="d2" from="l0" to="l1" priority="10" numLanes="3" speed="39.00" spreadType="right">
        <lane index="0" width="3.75" speed="39.00"/>
        <lane index="1" width="3.75" speed="39.00"/>
        <lane index="2" width="3.75" speed="39.00"/>
    </edge>
</edges>
