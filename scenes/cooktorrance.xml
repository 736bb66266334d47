<scene version="3.0.0">
    <!-- The `cooktorrance` plugin alone: a gold sphere, the Walter et al.
         microfacet lobe with the conductor Fresnel term of a tabulated metal.
         Smaller alpha gives a sharper reflection of the light; ggx has longer
         tails than beckmann at the same alpha.
         Parameters ($name, -D name=value): spp (64), res_x (320), res_y (240),
         alpha (0.2), distribution (ggx: ggx or beckmann), material (Au: Cu,
         Au, Ag, Al, Cr, ... of Mitsuba's IOR tables), shadowing (smith: smith
         or vcavity). Lighting: key (40: the point light's intensity), environment (constant, studio or sunsky),
         ambient (0.05: the constant sky's radiance), env_scale (1). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="320"/>
    <default name="res_y" value="240"/>
    <default name="alpha" value="0.2"/>
    <default name="distribution" value="ggx"/>
    <default name="material" value="Au"/>
    <default name="shadowing" value="smith"/>
    <default name="key" value="40"/>
    <default name="environment" value="constant"/>
    <default name="ambient" value="0.05"/>
    <default name="env_scale" value="1"/>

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
        <rgb name="intensity" value="$key"/>
    </emitter>
    <!-- The environment: environments/$environment.xml (constant: the grey sky of radiance $ambient;
         studio: softboxes over a gradient; sunsky: Mitsuba's sun and sky), scaled by $env_scale. -->
    <include filename="environments/$environment.xml"/>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <translate y="0.5"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="$distribution"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="$material"/>
            <string name="shadowing" value="$shadowing"/>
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
