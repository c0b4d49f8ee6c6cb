<?xml version="1.0" encoding="UTF-8"?>
<component type="desktop-application">
  <id>org.teesim.TeeTrainer</id>
  <metadata_license>CC0-1.0</metadata_license>
  <name>TEE Trainer</name>
  <summary>Transesophageal echocardiography navigation trainer</summary>
  <description>
    <p>
      Steer a simulated transesophageal echocardiography (TEE) probe inside a patient's
      oesophagus to the standard heart views. The window shows the live simulated ultrasound
      image beside the goal view, a 3D view of the heart with the probe at its current and
      goal pose, and guidance arrows from an embedded reinforcement-learning policy.
    </p>
  </description>
  <launchable type="desktop-id">org.teesim.TeeTrainer.desktop</launchable>
  <provides>
    <binary>tee-trainer</binary>
    <binary>tee-cli</binary>
  </provides>
  <categories>
    <category>Education</category>
    <category>MedicalSoftware</category>
  </categories>
  <content_rating type="oars-1.1"/>
</component>
