<scene version="3.0.0">
    <!-- scenes/phong.xml with the mesh replaced by an analytic <shape type="sphere">: the scene of
         bench/bench_startup.py that pays the rasterizer's icosphere tessellation (Mitsuba's path
         tracer intersects the sphere itself). Parameters as in scenes/phong.xml. -->
    <default name="spp" value="64"/>
    <default name="res_x" value="320"/>
    <default name="res_y" value="240"/>
    <default name="exponent" value="30"/>
    <default name="lobe" value="blinn"/>
    <default name="specular" value="0.3"/>

    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world">
            <lookat origin="0, 1.4, 6.5" target="0, 0.35, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res_x"/>
            <integer name="height" value="$res_y"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>

    <emitter type="point">
        <point name="position" x="2.5" y="4" z="5"/>
        <rgb name="intensity" value="40"/>
    </emitter>
    <emitter type="constant">
        <rgb name="radiance" value="0.05"/>
    </emitter>

    <shape type="sphere">

        <transform name="to_world">
            <translate y="0.5"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.45, 0.08, 0.05"/>
            <float name="specular_reflectance" value="$specular"/>
            <float name="exponent" value="$exponent"/>
            <string name="lobe" value="$lobe"/>
        </bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="5"/>
            <translate y="-0.5"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.4, 0.4, 0.45"/>
        </bsdf>
    </shape>
</scene>
