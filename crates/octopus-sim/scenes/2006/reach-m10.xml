<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by -10 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='0.1662 0.9855' mass='1' />
    <lower velocity='0 0' position='-0.0862 0.0145' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.1273 0.7348' mass='0.9900990099' />
    <lower velocity='0 0' position='0.8847 -0.2379' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.0982 0.4823' mass='0.9803921569' />
    <lower velocity='0 0' position='1.8475 -0.4787' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.0709 0.2397' mass='0.9708737864' />
    <lower velocity='0 0' position='2.8184 -0.7312' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.0319 -0.011' mass='0.9615384615' />
    <lower velocity='0 0' position='3.7911 -0.9738' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.0046 -0.2535' mass='0.9523809524' />
    <lower velocity='0 0' position='4.762 -1.2262' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.9755 -0.506' mass='0.8433962264' />
    <lower velocity='0 0' position='5.7231 -1.4769' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.9464 -0.7584' mass='0.8345794393' />
    <lower velocity='0 0' position='6.6957 -1.7195' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.9092 -0.9993' mass='0.8259259259' />
    <lower velocity='0 0' position='7.6666 -1.9719' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.8801 -1.2517' mass='0.8174311927' />
    <lower velocity='0 0' position='8.6277 -2.2226' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='9.8528 -1.4943' mass='0.7090909091' />
    <lower velocity='0 0' position='9.6003 -2.4652' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
