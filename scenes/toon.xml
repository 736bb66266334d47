<scene version="3.0.0">
    <!-- The `toon` plugin alone: cel shading of a blue sphere. The cosine
         l.n is replaced by the lower end of its band (edges at k/bands), so the
         sphere shows `bands` flat tones (the darkest is 0); `smooth` > 0 ramps
         each edge linearly over that width (at most 1/bands); the highlight
         band is lit where n.h is within highlight_size of 1.
         Parameters ($name, -D name=value): spp (64), res_x (320), res_y (240),
         bands (4: 1 to 4096), smooth (0), highlight (0.12: highlight_size). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="320"/>
    <default name="res_y" value="240"/>
    <default name="bands" value="4"/>
    <default name="smooth" value="0"/>
    <default name="highlight" value="0.12"/>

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

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <translate y="0.5"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.2, 0.45, 0.8"/>
            <integer name="bands" value="$bands"/>
            <float name="smooth" value="$smooth"/>
            <float name="specular_reflectance" value="0.5"/>
            <float name="highlight_size" value="$highlight"/>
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
