<?xml version="1.0" encoding="utf-8"?>
<!-- scenes/dragon-room.toml for Mitsuba 3: the Cornell box with the full-resolution Stanford
     dragon (871,306 triangles) in place of the bunny, written as cornell-box.xml is (box
     filter, face normals, two-sided diffuse, a black light that only emits). The mesh is
     fetched by scripts/fetch-meshes.sh (plain PLY beside the .gz: Mitsuba reads no gzip).
     `kairos render scenes/dragon-room.xml` renders what the TOML file does. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="256"/>
    <default name="height" value="256"/>
    <default name="max_depth" value="5"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
        <integer name="rr_depth" value="5"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 1, 3.9" target="0, 1, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <string name="pixel_format" value="rgb"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <bsdf type="twosided" id="white">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.725, 0.71, 0.68"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="red">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.63, 0.065, 0.05"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="green">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.14, 0.45, 0.091"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="dragon">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.6, 0.55"/></bsdf>
    </bsdf>
    <bsdf type="diffuse" id="black">
        <rgb name="reflectance" value="0"/>
    </bsdf>

    <!-- floor y = 0, ceiling y = 2, back z = -1, left x = -1 (red), right x = 1 (green) -->
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="90"/><translate y="2"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><translate y="1" z="-1"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate y="1" angle="90"/><translate x="-1" y="1"/></transform>
        <ref id="red"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate y="1" angle="-90"/><translate x="1" y="1"/></transform>
        <ref id="green"/>
    </shape>

    <!-- the light: 0.5 x 0.5 just under the ceiling, facing down -->
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.25"/><rotate x="1" angle="90"/><translate y="1.98"/></transform>
        <ref id="black"/>
        <emitter type="area"><rgb name="radiance" value="17, 12, 4"/></emitter>
    </shape>

    <!-- dragon: 1.4 wide, standing on the floor, facing the camera at a slant -->
    <shape type="ply">
        <string name="filename" value="../data/meshes/dragon_vrip.ply"/>
        <boolean name="face_normals" value="true"/>
        <transform name="to_world">
            <scale value="7"/>
            <rotate y="1" angle="-20"/>
            <translate y="-0.371" z="-0.1"/>
        </transform>
        <ref id="dragon"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale value="0.15"/><rotate y="1" angle="30"/><translate x="0.7" y="0.15" z="0.6"/></transform>
        <ref id="white"/>
    </shape>
</scene>
