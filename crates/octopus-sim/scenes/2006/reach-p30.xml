<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by 30 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='-0.1754 0.953' mass='1' />
    <lower velocity='0 0' position='0.2554 0.047' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='0.722 1.3787' mass='0.9900990099' />
    <lower velocity='0 0' position='1.1614 0.4777' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.628 1.8094' mass='0.9803921569' />
    <lower velocity='0 0' position='2.0537 0.9121' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.5291 2.2488' mass='0.9708737864' />
    <lower velocity='0 0' position='2.9598 1.3428' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.4264 2.6745' mass='0.9615384615' />
    <lower velocity='0 0' position='3.8608 1.7822' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.3274 3.1139' mass='0.9523809524' />
    <lower velocity='0 0' position='4.7668 2.2129' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.2335 3.5446' mass='0.8433962264' />
    <lower velocity='0 0' position='5.6642 2.6386' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.1395 3.9754' mass='0.8345794393' />
    <lower velocity='0 0' position='6.5652 3.078' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.0319 4.4097' mass='0.8259259259' />
    <lower velocity='0 0' position='7.4712 3.5087' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.9379 4.8405' mass='0.8174311927' />
    <lower velocity='0 0' position='8.3686 3.9344' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.8389 5.2798' mass='0.7090909091' />
    <lower velocity='0 0' position='9.2696 4.3738' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
