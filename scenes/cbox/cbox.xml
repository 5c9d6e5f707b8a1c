<!-- The classic Cornell box (five walls, two boxes, an area light; 32 triangles), as
     ../shared/bench/cornell-box/ gives it for the efficiency comparison with Mitsuba 3
     (specs/experiments/efficiency.toml). -->
<scene version="3.0.0">
    <!-- override with mi.load_file(path, spp=..., max_depth=..., rr_depth=...) -->
    <default name="spp" value="64"/>
    <default name="max_depth" value="5"/>
    <default name="rr_depth" value="5"/>
    <default name="res" value="256"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
        <integer name="rr_depth" value="$rr_depth"/>
        <boolean name="hide_emitters" value="false"/>
    </integrator>

    <sensor type="perspective">
        <string name="fov_axis" value="x"/>
        <float name="fov" value="40.0"/>
        <float name="near_clip" value="0.001"/>
        <float name="far_clip" value="1000"/>
        <transform name="to_world">
            <lookat origin="0, 0, 3.9" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <string name="pixel_format" value="rgb"/>
            <string name="component_format" value="float32"/>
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

    <shape type="obj" id="floor">
        <string name="filename" value="floor.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="ceiling">
        <string name="filename" value="ceiling.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="back">
        <string name="filename" value="back.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="left">
        <string name="filename" value="left.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="red"/>
    </shape>
    <shape type="obj" id="right">
        <string name="filename" value="right.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="green"/>
    </shape>
    <shape type="obj" id="shortbox">
        <string name="filename" value="shortbox.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="tallbox">
        <string name="filename" value="tallbox.obj"/>
        <boolean name="face_normals" value="true"/>
        <ref id="white"/>
    </shape>

    <shape type="obj" id="light">
        <string name="filename" value="light.obj"/>
        <boolean name="face_normals" value="true"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0, 0, 0"/></bsdf>
        <emitter type="area"><rgb name="radiance" value="17, 12, 4"/></emitter>
    </shape>
</scene>
