<scene version="3.0.0">
    <!-- Copper, Beckmann alpha = $alpha (0.2). Left: the `cooktorrance` plugin
         with the Beckmann distribution (Smith shadowing). Middle: Mitsuba's own
         roughconductor with the same parameters: the two are the same image up
         to Monte Carlo noise (mitsuba-shade verify checks the BSDFs to float
         noise). Right: `cooktorrance` with Cook and Torrance's V-cavity
         shadowing, darker only where light or view graze the surface. The GGX
         twin of this scene is cooktorrance_vs_roughconductor.xml.
         Parameters ($name, -D name=value): spp (64), res_x (480), res_y (270),
         alpha (0.2), material (Cu). Lighting: key (60: the point light's intensity), environment (constant, studio or sunsky),
         ambient (0.25: the constant sky's radiance), env_scale (1). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="480"/>
    <default name="res_y" value="270"/>
    <default name="alpha" value="0.2"/>
    <default name="material" value="Cu"/>
    <default name="key" value="60"/>
    <default name="environment" value="constant"/>
    <default name="ambient" value="0.25"/>
    <default name="env_scale" value="1"/>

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
        <rgb name="intensity" value="$key"/>
    </emitter>
    <!-- The environment: environments/$environment.xml (constant: the grey sky of radiance $ambient;
         studio: softboxes over a gradient; sunsky: Mitsuba's sun and sky), scaled by $env_scale. -->
    <include filename="environments/$environment.xml"/>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.8"/>
            <translate x="-2.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="beckmann"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="$material"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.8"/>
            <translate x="0.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="roughconductor">
            <string name="distribution" value="beckmann"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="$material"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.8"/>
            <translate x="2.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="beckmann"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="$material"/>
            <string name="shadowing" value="vcavity"/>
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
