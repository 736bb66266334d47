<scene version="3.0.0">
    <!-- A Cornell box (walls at +-1, open at the front) lit by a point light below
         the ceiling (a point light rather than an area light: the rasterizer
         lights with point, directional and constant emitters only), every
         wall and object one of the plugins. Walls: `phong` without a specular lobe (white floor, ceiling and back, red left,
         green right): a Lambertian surface, the same as Mitsuba's diffuse.
         Tall box: aluminium `cooktorrance` (GGX, alpha $alpha). Spheres: glossy
         `phong` (exponent $exponent, front right) and `toon` with 4 bands (on the
         box). The path tracer shows shadows and colour bleeding; the
         rasterizer shades direct light only, with no shadows.
         Parameters ($name, -D name=value): spp (64), res_x (320), res_y (320),
         alpha (0.25), exponent (60). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="320"/>
    <default name="res_y" value="320"/>
    <default name="alpha" value="0.25"/>
    <default name="exponent" value="60"/>

    <integrator type="path">
        <integer name="max_depth" value="5"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 0, 3.9" target="0, 0, 0" up="0, 1, 0"/>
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
        <point name="position" x="0" y="0.55" z="0.3"/>
        <rgb name="intensity" value="3"/>
    </emitter>
    <emitter type="constant">
        <rgb name="radiance" value="0.02"/>
    </emitter>

    <!-- floor (normal +y) -->
    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <translate y="-1"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.72, 0.72, 0.68"/>
            <float name="specular_reflectance" value="0"/>
        </bsdf>
    </shape>

    <!-- ceiling (normal -y) -->
    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <translate y="1"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.72, 0.72, 0.68"/>
            <float name="specular_reflectance" value="0"/>
        </bsdf>
    </shape>

    <!-- back wall (normal +z) -->
    <shape type="rectangle">
        <transform name="to_world">
            <translate z="-1"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.72, 0.72, 0.68"/>
            <float name="specular_reflectance" value="0"/>
        </bsdf>
    </shape>

    <!-- left wall (normal +x) -->
    <shape type="rectangle">
        <transform name="to_world">
            <rotate y="1" angle="90"/>
            <translate x="-1"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.63, 0.07, 0.05"/>
            <float name="specular_reflectance" value="0"/>
        </bsdf>
    </shape>

    <!-- right wall (normal -x) -->
    <shape type="rectangle">
        <transform name="to_world">
            <rotate y="1" angle="-90"/>
            <translate x="1"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.12, 0.45, 0.09"/>
            <float name="specular_reflectance" value="0"/>
        </bsdf>
    </shape>

    <!-- tall box -->
    <shape type="cube">
        <transform name="to_world">
            <scale x="0.3" y="0.6" z="0.3"/>
            <rotate y="1" angle="25"/>
            <translate x="-0.4" y="-0.4" z="-0.35"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="Al"/>
        </bsdf>
    </shape>

    <!-- glossy phong sphere -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.3"/>
            <translate x="0.4" y="-0.7" z="0.35"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.15, 0.25, 0.6"/>
            <float name="specular_reflectance" value="0.4"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>

    <!-- toon sphere on the tall box -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.25"/>
            <translate x="-0.4" y="0.45" z="-0.35"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.6, 0.15"/>
            <integer name="bands" value="4"/>
        </bsdf>
    </shape>
</scene>
