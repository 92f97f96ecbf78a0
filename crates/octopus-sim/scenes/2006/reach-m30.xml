<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by -30 degrees about its base centre (scripts/gen_xml_scenes.py) -->
<config>

<constants>
    <frictionTangential>0.2</frictionTangential>
    <frictionPerpendicular>1</frictionPerpendicular>
    <pressure>10</pressure>
    <gravity>0.01</gravity>
    <surfaceLevel>5</surfaceLevel>
    <buoyancy>0.08</buoyancy>
    <muscleActive>0.1</muscleActive>
    <musclePassive>0.05</musclePassive>
    <muscleNormalizedMinLength>0.4</muscleNormalizedMinLength>
    <muscleDamping>-0.3</muscleDamping>
    <repulsionConstant>0.04</repulsionConstant>
    <repulsionPower>2.3</repulsionPower>
    <repulsionThreshold>0.7</repulsionThreshold>
</constants>

<environment>

<targetTask timeLimit="1000" stepReward="-0.01">
    <target position="9 -1" reward="10" />
</targetTask>

<arm>
  <nodePair>
    <upper velocity='0 0' position='0.3246 0.913' mass='1' />
    <lower velocity='0 0' position='-0.2446 0.087' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.142 0.3487' mass='0.9900990099' />
    <lower velocity='0 0' position='0.5814 -0.4823' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.968 -0.2206' mass='0.9803921569' />
    <lower velocity='0 0' position='1.4037 -1.0379' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.7991 -0.7812' mass='0.9708737864' />
    <lower velocity='0 0' position='2.2298 -1.6072' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.6164 -1.3455' mass='0.9615384615' />
    <lower velocity='0 0' position='3.0608 -2.1678' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.4474 -1.9061' mass='0.9523809524' />
    <lower velocity='0 0' position='3.8868 -2.7371' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.2735 -2.4754' mass='0.8433962264' />
    <lower velocity='0 0' position='4.7042 -3.3014' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.0995 -3.0446' mass='0.8345794393' />
    <lower velocity='0 0' position='5.5352 -3.862' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.9219 -3.6003' mass='0.8259259259' />
    <lower velocity='0 0' position='6.3612 -4.4313' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.7479 -4.1695' mass='0.8174311927' />
    <lower velocity='0 0' position='7.1786 -4.9956' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.5789 -4.7302' mass='0.7090909091' />
    <lower velocity='0 0' position='8.0096 -5.5562' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
