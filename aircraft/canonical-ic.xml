<?xml version="1.0"?>
<initialize name="fdm_explorer-canonical" version="2.0">
  <position frame="ECEF" unit="FT">
    <x> 20935646.0 </x>
    <y> 0.0 </y>
    <z> 0.0 </z>
  </position>
  <orientation unit="DEG" frame="LOCAL">
    <roll> 0.0 </roll>
    <pitch> 0.0 </pitch>
    <yaw> 0.0 </yaw>
  </orientation>
  <velocity unit="FT/SEC" frame="LOCAL">
    <x> 800.0 </x>
    <y> 0.0 </y>
    <z> 0.0 </z>
  </velocity>
</initialize>
