<scene version="3.0.0">
    <!-- Left: the `toon` plugin with the classic four hard bands of cel
         shading ([0.75, 1] -> 0.75, [0.5, 0.75) -> 0.5, ...) and a highlight
         band. Middle: three bands with smoothed edges. Right: Mitsuba's diffuse
         with the same colour, for reference (toon's albedo is 0.75 of it).
         Parameters ($name, -D name=value): spp (64), res_x (480), res_y (270). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="480"/>
    <default name="res_y" value="270"/>
    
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
            <scale value="0.8"/>
            <translate x="-2.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.2, 0.45, 0.8"/>
            <float name="specular_reflectance" value="0.5"/>
            <float name="highlight_size" value="0.12"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.8"/>
            <translate x="0.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="toon">
            <rgb name="reflectance" value="0.2, 0.45, 0.8"/>
            <integer name="bands" value="3"/>
            <float name="smooth" value="0.08"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.8"/>
            <translate x="2.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.2, 0.45, 0.8"/>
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
