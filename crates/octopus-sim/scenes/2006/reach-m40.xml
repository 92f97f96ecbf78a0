<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by -40 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='0.392 0.8573' mass='1' />
    <lower velocity='0 0' position='-0.312 0.1427' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.099 0.1597' mass='0.9900990099' />
    <lower velocity='0 0' position='0.4026 -0.5614' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.8136 -0.5444' mass='0.9803921569' />
    <lower velocity='0 0' position='1.116 -1.2514' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.5347 -1.2408' mass='0.9708737864' />
    <lower velocity='0 0' position='1.8306 -1.9554' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.2416 -1.9385' mass='0.9615384615' />
    <lower velocity='0 0' position='2.5516 -2.6518' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.9627 -2.6349' mass='0.9523809524' />
    <lower velocity='0 0' position='3.2663 -3.3559' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.6773 -3.3389' mass='0.8433962264' />
    <lower velocity='0 0' position='3.9732 -4.0536' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.3919 -4.043' mass='0.8345794393' />
    <lower velocity='0 0' position='4.6943 -4.75' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.1053 -4.733' mass='0.8259259259' />
    <lower velocity='0 0' position='5.4089 -5.454' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.8199 -5.4371' mass='0.8174311927' />
    <lower velocity='0 0' position='6.1159 -6.1517' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.541 -6.1335' mass='0.7090909091' />
    <lower velocity='0 0' position='6.8369 -6.8481' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
