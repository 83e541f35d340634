<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout of a mmam bag: the Foxglove layout's plots (config/layouts/foxglove.json;
     PlotJuggler has no 3D or diagnostics panel). Open the bag's .mcap first (Load data), then
     Layout -> Load (docs/bags.md "Viewing a bag"). Series are <topic>/<field>. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="mmam" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.34;0.33;0.33" count="3">
     <DockArea name="tip position y [m]: truth, estimate, vision">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="5" top="0.01" bottom="-0.01"/>
       <limitY/>
       <curve name="/mmam/truth/tip_position" color="#1f77b4"/>
       <curve name="/mmam/estimate/position" color="#ff7f0e"/>
       <curve name="/mmam/vision/position" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="proof-mass stroke s = Y - y [m]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="5" top="0.005" bottom="-0.005"/>
       <limitY/>
       <curve name="/mmam/lvdt/stroke" color="#9467bd"/>
       <curve name="/mmam/truth/stroke" color="#8c564b"/>
      </plot>
     </DockArea>
     <DockArea name="commands [V]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="5" top="10" bottom="-10"/>
       <limitY/>
       <curve name="/mmam/command/coil_voltage" color="#d62728"/>
       <curve name="/mmam/command/base_voltage" color="#17becf"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <previouslyLoaded_Datafiles/>
 <customMathEquations/>
 <snippets/>
</root>
