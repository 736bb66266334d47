<scene version="3.0.0">
    <!-- Copper weathering: a polished copper sphere and plate (`cooktorrance`,
         material Cu, GGX) that roughen and grow a green patina in patches.
         Time t runs from 0 (freshly polished) to 1 (decades outdoors).
         Roughness: alpha goes 0.03 -> 0.3 along a tabulated sqrt(t) curve,
         the parabolic rate law of a growing corrosion film (thickness grows as
         sqrt(t) once the film itself slows the diffusion through it: Wagner's
         theory of oxidation; for copper in air the first layer is cuprite,
         Cu2O). Patina: a `blendbsdf` whose weight (0 -> 0.8) is a
         `timevarying` sigmoid (steepness 8) with rate 1.3 and an offset map
         (textures/patina_offset.exr): the green basic copper sulphate
         (brochantite) appears in blotches first and then spreads, as in
         Graedel, Nassau and Franey, "Copper patinas formed in the atmosphere",
         Corrosion Science 27 (1987). The patina colour is a measured-looking
         verdigris green (0.2, 0.45, 0.35). A still at another moment:
         -D time=T; an animation: mitsuba-shade animate (it opens the shutter
         at each frame's time).
         Parameters ($name, -D name=value): spp (64), res_x (320), res_y (180),
         time (0.6: the moment of the still, the sensor's shutter time). Lighting: key (45: the point light's intensity), environment (constant, studio or sunsky),
         ambient (0.25: the constant sky's radiance), env_scale (1). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="320"/>
    <default name="res_y" value="180"/>
    <default name="time" value="0.6"/>
    <default name="key" value="45"/>
    <default name="environment" value="constant"/>
    <default name="ambient" value="0.25"/>
    <default name="env_scale" value="1"/>

    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="35"/>
        <float name="shutter_open" value="$time"/>
        <float name="shutter_close" value="$time"/>
        <transform name="to_world">
            <lookat origin="0, 1.2, 6.5" target="0, 0.1, 0" up="0, 1, 0"/>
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
        <point name="position" x="2.0" y="3.5" z="5.5"/>
        <rgb name="intensity" value="$key"/>
    </emitter>
    <!-- The environment: environments/$environment.xml (constant: the grey sky of radiance $ambient;
         studio: softboxes over a gradient; sunsky: Mitsuba's sun and sky), scaled by $env_scale. -->
    <include filename="environments/$environment.xml"/>

    <texture type="timevarying" id="roughening">
        <float name="start" value="0.03"/>
        <float name="end" value="0.3"/>
        <string name="curve" value="tabulated"/>
        <string name="values" value="0, 0.354, 0.5, 0.612, 0.707, 0.791, 0.866, 0.935, 1"/>
    </texture>
    <texture type="timevarying" id="patina">
        <float name="start" value="0"/>
        <float name="end" value="0.8"/>
        <string name="curve" value="sigmoid"/>
        <float name="steepness" value="8"/>
        <float name="rate" value="1.3"/>
        <texture type="bitmap" name="offset">
            <string name="filename" value="textures/patina_offset.exr"/>
            <boolean name="raw" value="true"/>
        </texture>
    </texture>
    <bsdf type="blendbsdf" id="weathered_copper">
        <ref name="weight" id="patina"/>
        <bsdf type="cooktorrance">
            <string name="material" value="Cu"/>
            <string name="distribution" value="ggx"/>
            <ref name="alpha" id="roughening"/>
        </bsdf>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.2, 0.45, 0.35"/>
        </bsdf>
    </bsdf>

    <shape type="ply">
        <string name="filename" value="meshes/uvsphere.ply"/>
        <transform name="to_world">
            <rotate y="1" angle="-60"/>
            <translate x="-1.1" y="0.1" z="0"/>
        </transform>
        <ref id="weathered_copper"/>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.9"/>
            <rotate y="1" angle="-25"/>
            <translate x="1.2" y="0.1" z="0"/>
        </transform>
        <ref id="weathered_copper"/>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="6"/>
            <translate y="-0.9"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.35, 0.35, 0.35"/>
        </bsdf>
    </shape>
</scene>
