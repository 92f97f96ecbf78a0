<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by -20 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='0.2486 0.9562' mass='1' />
    <lower velocity='0 0' position='-0.1686 0.0438' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.1515 0.5424' mass='0.9900990099' />
    <lower velocity='0 0' position='0.7437 -0.3734' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.0639 0.1252' mass='0.9803921569' />
    <lower velocity='0 0' position='1.6501 -0.7777' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.9796 -0.2826' mass='0.9708737864' />
    <lower velocity='0 0' position='2.5624 -1.1949' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.8825 -0.6964' mass='0.9615384615' />
    <lower velocity='0 0' position='3.4782 -1.6027' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.7983 -1.1042' mass='0.9523809524' />
    <lower velocity='0 0' position='4.3905 -2.0199' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.7106 -1.5214' mass='0.8433962264' />
    <lower velocity='0 0' position='5.2934 -2.4337' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.623 -1.9386' mass='0.8345794393' />
    <lower velocity='0 0' position='6.2092 -2.8415' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.5293 -2.3429' mass='0.8259259259' />
    <lower velocity='0 0' position='7.1215 -3.2587' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.4416 -2.7601' mass='0.8174311927' />
    <lower velocity='0 0' position='8.0245 -3.6725' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='9.3574 -3.1679' mass='0.7090909091' />
    <lower velocity='0 0' position='8.9402 -4.0803' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
