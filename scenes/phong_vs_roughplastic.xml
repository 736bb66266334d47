<scene version="3.0.0">
    <!-- Left: the `phong` plugin (Blinn lobe, n = 30). Right: Mitsuba's own
         roughplastic at the equivalent Beckmann roughness alpha = sqrt(2/(n+2)) = 0.25.
         Same diffuse colour; specular_reflectance 0.06 is close to the plastic's
         Fresnel reflectance near normal incidence, so the highlights look alike.
         Parameters ($name, -D name=value): spp (64), res_x (480), res_y (270),
         exponent (30). The plastic's alpha is written out (0.25): when changing
         the exponent, edit it to sqrt(2/(exponent+2)) (100 -> 0.14, 300 -> 0.081). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="480"/>
    <default name="res_y" value="270"/>
    <default name="exponent" value="30"/>

    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.6, 8.5" target="0, 0.2, 0" up="0, 1, 0"/>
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
        <point name="position" x="2.5" y="4" z="7"/>
        <rgb name="intensity" value="60"/>
    </emitter>
    <emitter type="constant">
        <rgb name="radiance" value="0.05"/>
    </emitter>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <translate x="-1.25" y="0.5" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.35, 0.06, 0.04"/>
            <float name="specular_reflectance" value="0.06"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <translate x="1.25" y="0.5" z="0"/>
        </transform>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.35, 0.06, 0.04"/>
            <float name="alpha" value="0.25"/>
        </bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="6"/>
            <translate y="-0.5"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.4, 0.4, 0.45"/>
        </bsdf>
    </shape>
</scene>
