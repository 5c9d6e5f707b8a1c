<?xml version="1.0" encoding="utf-8"?>
<!-- The Stanford bunny on a floor under a constant sky, with a small area light above: both
     kinds of emitter at once, so next-event estimation chooses between them and MIS weighs
     each against the bounce. Renders the same in Mitsuba 3 and kairos (box filter, face
     normals, linear RGB). `kairos render scenes/bunny-sky.xml`; the reference test renders
     it in both. -->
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
        <float name="fov" value="35"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0.6, 0.9, 2.4" target="0, 0.35, 0" up="0, 1, 0"/>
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

    <emitter type="constant">
        <rgb name="radiance" value="0.6, 0.7, 0.9"/>
    </emitter>

    <bsdf type="twosided" id="floor">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.6, 0.5"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="bunny">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.8, 0.8, 0.75"/></bsdf>
    </bsdf>
    <bsdf type="diffuse" id="black">
        <rgb name="reflectance" value="0"/>
    </bsdf>

    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="1.5"/></transform>
        <ref id="floor"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.2"/><rotate x="1" angle="90"/><translate x="-0.4" y="1.5" z="0.3"/></transform>
        <ref id="black"/>
        <emitter type="area"><rgb name="radiance" value="30, 24, 16"/></emitter>
    </shape>
    <shape type="ply">
        <string name="filename" value="../apps/pathtracer/assets/bunny.ply"/>
        <boolean name="face_normals" value="true"/>
        <transform name="to_world">
            <scale value="0.11102896"/>
            <translate x="0.00053432" y="0.00034963" z="-0.10448590"/>
        </transform>
        <ref id="bunny"/>
    </shape>
</scene>
