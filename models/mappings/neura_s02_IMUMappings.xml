<?xml version="1.0" encoding="UTF-8" ?>
<!-- NeuRA sparse dataset, subject S02: the paper's 7-sensor layout as an
     OpenSense IMU mapping (the same as neura_s02.tsv). name_in_model uses the
     OpenSim body names; `mocap import` translates them to the lower_body
     sensors (docs/import.md). -->
<OpenSimDocument Version="40000">
	<XsensDataReaderSettings>
		<data_folder>rawimu</data_folder>
		<trial_prefix>S02-Trial-Walk-1-000</trial_prefix>
		<ExperimentalSensors>
			<ExperimentalSensor name="_00B40B91">
				<name_in_model>pelvis_imu</name_in_model>
			</ExperimentalSensor>
			<ExperimentalSensor name="_00B40C3C">
				<name_in_model>femur_r_imu</name_in_model>
			</ExperimentalSensor>
			<ExperimentalSensor name="_00B40C35">
				<name_in_model>tibia_r_imu</name_in_model>
			</ExperimentalSensor>
			<ExperimentalSensor name="_00B40C48">
				<name_in_model>calcn_r_imu</name_in_model>
			</ExperimentalSensor>
			<ExperimentalSensor name="_00B40C45">
				<name_in_model>femur_l_imu</name_in_model>
			</ExperimentalSensor>
			<ExperimentalSensor name="_00B40BA5">
				<name_in_model>tibia_l_imu</name_in_model>
			</ExperimentalSensor>
			<ExperimentalSensor name="_00B40C55">
				<name_in_model>calcn_l_imu</name_in_model>
			</ExperimentalSensor>
		</ExperimentalSensors>
	</XsensDataReaderSettings>
</OpenSimDocument>
