<?xml version="1.0"?>
<package format="2">
  <name>drake_hopleg</name>
  <version>0.1.0</version>
  <description>The compliant hopping leg of Dallali et al., "Can Active Impedance Protect Robots
    from Landing Impact?" (Humanoids 2014), for Drake.</description>
  <maintainer email="noreply@example.com">drake_hopleg developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
