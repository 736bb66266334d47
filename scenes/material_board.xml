<scene version="3.0.0">
    <!-- A material board, one sphere per material, three rows.
         Top: `cooktorrance` conductors Cu, Au, Ag, Al, Cr (GGX, alpha =
         $alpha), then a dielectric Fresnel layer (polypropylene, IOR 1.49) and
         a Schlick layer (f0 = 0.04), both over a red Lambertian base.
         Middle: `phong` exponents 1, 3, 10, 30, 100, 300, 1000 (Blinn lobe,
         ks = 0.3): the highlight shrinks and brightens as n grows.
         Bottom: `toon` with 2, 3, 4, 5, 6 and 8 hard bands, then 4 bands with
         smooth = 0.1.
         Parameters ($name, -D name=value): spp (64), res_x (480), res_y (270),
         alpha (0.15). Lighting: key (160: the point light's intensity), environment (constant, studio or sunsky),
         ambient (0.15: the constant sky's radiance), env_scale (1). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="480"/>
    <default name="res_y" value="270"/>
    <default name="alpha" value="0.15"/>
    <default name="key" value="160"/>
    <default name="environment" value="constant"/>
    <default name="ambient" value="0.15"/>
    <default name="env_scale" value="1"/>

    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 0.6, 11" target="0, 0, 0" up="0, 1, 0"/>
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
        <point name="position" x="4" y="6" z="9"/>
        <rgb name="intensity" value="$key"/>
    </emitter>
    <!-- The environment: environments/$environment.xml (constant: the grey sky of radiance $ambient;
         studio: softboxes over a gradient; sunsky: Mitsuba's sun and sky), scaled by $env_scale. -->
    <include filename="environments/$environment.xml"/>

    <!-- conductor Cu -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-3.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="Cu"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-2.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="Au"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-1.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="Ag"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="0.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="Al"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="1.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="material" value="Cr"/>
        </bsdf>
    </shape>

    <!-- dielectric base -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="2.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="fresnel" value="dielectric"/>
            <string name="int_ior" value="polypropylene"/>
            <rgb name="diffuse_reflectance" value="0.45, 0.08, 0.05"/>
        </bsdf>
    </shape>

    <!-- Schlick base -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="3.0" y="1.1" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="$alpha"/>
            <string name="fresnel" value="schlick"/>
            <float name="f0" value="0.04"/>
            <rgb name="diffuse_reflectance" value="0.45, 0.08, 0.05"/>
        </bsdf>
    </shape>

    <!-- phong exponents 1 .. 1000 -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-3.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="1"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-2.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="3"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-1.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="10"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="0.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="30"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="1.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="100"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="2.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="300"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="3.0" y="0.0" z="0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.1, 0.25, 0.45"/>
            <float name="specular_reflectance" value="0.3"/>
            <float name="exponent" value="1000"/>
        </bsdf>
    </shape>

    <!-- toon bands 2 .. 8, then 4 smoothed -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-3.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="2"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-2.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="3"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="-1.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="4"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="0.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="5"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="1.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="6"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="2.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="8"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.42"/>
            <translate x="3.0" y="-1.1" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.85, 0.45, 0.15"/>
            <integer name="bands" value="4"/>
            <float name="smooth" value="0.1"/>
        </bsdf>
    </shape>
</scene>
