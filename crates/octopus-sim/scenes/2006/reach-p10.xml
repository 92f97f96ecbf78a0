<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by 10 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='-0.0074 0.9993' mass='1' />
    <lower velocity='0 0' position='0.0874 0.0007' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='0.9814 1.0925' mass='0.9900990099' />
    <lower velocity='0 0' position='1.0861 0.0955' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.9801 1.1873' mass='0.9803921569' />
    <lower velocity='0 0' position='2.0732 0.1985' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.9771 1.2921' mass='0.9708737864' />
    <lower velocity='0 0' position='3.0719 0.2934' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.9659 1.3852' mass='0.9615384615' />
    <lower velocity='0 0' position='4.0689 0.3981' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.9629 1.4899' mass='0.9523809524' />
    <lower velocity='0 0' position='5.0676 0.4929' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.9616 1.5848' mass='0.8433962264' />
    <lower velocity='0 0' position='6.0565 0.5861' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.9603 1.6796' mass='0.8345794393' />
    <lower velocity='0 0' position='7.0534 0.6908' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.9474 1.7826' mass='0.8259259259' />
    <lower velocity='0 0' position='8.0521 0.7856' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.9461 1.8775' mass='0.8174311927' />
    <lower velocity='0 0' position='9.041 0.8788' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='9.9431 1.9822' mass='0.7090909091' />
    <lower velocity='0 0' position='10.0379 0.9835' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
