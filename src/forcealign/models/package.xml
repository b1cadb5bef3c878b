<?xml version="1.0"?>
<!-- Package manifest so that Drake's PackageMap (PopulateFromFolder, or an
     explicit Add("forcealign_models", <this folder>)) can resolve
     package://forcealign_models/... URLs.  Only <name> is read by Drake. -->
<package format="2">
  <name>forcealign_models</name>
  <version>0.1.0</version>
  <description>
    Robot models shipped with forcealign (offline, mesh-free), e.g. the
    KUKA LBR iiwa 7 R800 in iiwa7/iiwa7.sdf.
  </description>
  <maintainer email="forcealign@example.com">forcealign developers</maintainer>
  <license>BSD-3-Clause</license>
  <export>
  </export>
</package>
