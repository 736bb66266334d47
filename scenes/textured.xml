<scene version="3.0.0">
    <!-- Every plugin with textured parameters. Left: `phong` whose diffuse
         colour is a bitmap (textures/tiles.png, 64x64) and whose exponent is
         a checkerboard (sharp and broad highlights alternate). Middle: `toon`
         with a checkerboard reflectance. Right: gold `cooktorrance` with a
         checkerboard roughness and a checkerboard specular_reflectance. Floor:
         `phong` with a checkerboard diffuse colour and no specular lobe (the
         same image as Mitsuba's diffuse). The spheres are meshes with uv
         coordinates (meshes/uvsphere.ply, poles on the y axis). The
         rasterizer's bsdf model evaluates the BSDF, textures included, at each
         fragment's uv; its classic and toon models look a textured colour up
         at the face centroid (flat), the vertices (Gouraud) or each fragment
         (Phong), so the three frequencies show what each does to a texture.
         Parameters ($name, -D name=value): spp (64), res_x (480), res_y (270),
         checks (8: checkerboard tiles per unit of uv). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="480"/>
    <default name="res_y" value="270"/>
    <default name="checks" value="8"/>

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
        <string name="filename" value="meshes/uvsphere.ply"/>
        <transform name="to_world">
            <rotate y="1" angle="-60"/>
            <scale value="0.8"/>
            <translate x="-2.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="phong">
            <texture type="bitmap" name="diffuse_reflectance">
                <string name="filename" value="textures/tiles.png"/>
                <transform name="to_uv">
                    <scale x="2" y="1"/>
                </transform>
            </texture>
            <float name="specular_reflectance" value="0.15"/>
            <texture type="checkerboard" name="exponent">
                <float name="color0" value="15"/>
                <float name="color1" value="300"/>
                <transform name="to_uv">
                    <scale x="$checks" y="$checks"/>
                </transform>
            </texture>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/uvsphere.ply"/>
        <transform name="to_world">
            <rotate y="1" angle="-60"/>
            <scale value="0.8"/>
            <translate x="0.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="toon">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.85, 0.35, 0.2"/>
                <rgb name="color1" value="0.2, 0.45, 0.8"/>
                <transform name="to_uv">
                    <scale x="$checks" y="$checks"/>
                </transform>
            </texture>
            <integer name="bands" value="3"/>
            <float name="specular_reflectance" value="0.4"/>
            <float name="highlight_size" value="0.12"/>
        </bsdf>
    </shape>

    <shape type="ply">
        <string name="filename" value="meshes/uvsphere.ply"/>
        <transform name="to_world">
            <rotate y="1" angle="-60"/>
            <scale value="0.8"/>
            <translate x="2.0" y="0.3" z="0"/>
        </transform>
        <bsdf type="cooktorrance">
            <string name="material" value="Au"/>
            <string name="distribution" value="ggx"/>
            <texture type="checkerboard" name="alpha">
                <float name="color0" value="0.05"/>
                <float name="color1" value="0.4"/>
                <transform name="to_uv">
                    <scale x="$checks" y="$checks"/>
                </transform>
            </texture>
            <texture type="checkerboard" name="specular_reflectance">
                <float name="color0" value="1.0"/>
                <float name="color1" value="0.6"/>
                <transform name="to_uv">
                    <scale x="$checks" y="$checks"/>
                </transform>
            </texture>
        </bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="6"/>
            <translate y="-0.5"/>
        </transform>
        <bsdf type="phong">
            <texture type="checkerboard" name="diffuse_reflectance">
                <rgb name="color0" value="0.45, 0.45, 0.5"/>
                <rgb name="color1" value="0.25, 0.25, 0.28"/>
                <transform name="to_uv">
                    <scale x="$checks" y="$checks"/>
                </transform>
            </texture>
            <float name="specular_reflectance" value="0"/>
        </bsdf>
    </shape>
</scene>
