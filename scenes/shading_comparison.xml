<scene version="3.0.0">
    <!-- Shading frequency on coarse meshes, for the rasterizer (mitsuba-shade
         raster -s flat|gouraud|phong). Left to right: icospheres of subdivision
         1, 2, 3, 4 (80 to 5120 triangles) and a low-poly torus (120 triangles),
         all `phong` with a sharp Blinn highlight (exponent $exponent). Flat
         shading shows every facet, and the steps between facets look like
         bright and dark lines (Mach bands); Gouraud interpolates vertex colours,
         so on the coarse spheres the highlight, which falls between vertices,
         is dimmed or missed and polygonal; Phong interpolates normals and keeps
         it round at every subdivision. The path tracer shades with the
         interpolated normals too (the silhouettes stay polygonal).
         Parameters ($name, -D name=value): spp (64), res_x (480), res_y (200),
         exponent (80), specular (0.5). -->
    <default name="spp" value="64"/>
    <default name="res_x" value="480"/>
    <default name="res_y" value="200"/>
    <default name="exponent" value="80"/>
    <default name="specular" value="0.5"/>

    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="42"/>
        <transform name="to_world">
            <lookat origin="0, 0.8, 12" target="0, 0, 0" up="0, 1, 0"/>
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
        <point name="position" x="3" y="5" z="10"/>
        <rgb name="intensity" value="200"/>
    </emitter>
    <emitter type="constant">
        <rgb name="radiance" value="0.05"/>
    </emitter>

    <!-- icosphere, subdivision 1 -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere1.ply"/>
        <transform name="to_world">
            <scale value="0.75"/>
            <translate x="-3.6"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.5, 0.5, 0.5"/>
            <float name="specular_reflectance" value="$specular"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>

    <!-- icosphere, subdivision 2 -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere2.ply"/>
        <transform name="to_world">
            <scale value="0.75"/>
            <translate x="-1.8"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.5, 0.5, 0.5"/>
            <float name="specular_reflectance" value="$specular"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>

    <!-- icosphere, subdivision 3 -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere3.ply"/>
        <transform name="to_world">
            <scale value="0.75"/>
            <translate x="0.0"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.5, 0.5, 0.5"/>
            <float name="specular_reflectance" value="$specular"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>

    <!-- icosphere, subdivision 4 -->
    <shape type="ply">
        <string name="filename" value="meshes/icosphere4.ply"/>
        <transform name="to_world">
            <scale value="0.75"/>
            <translate x="1.8000000000000003"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.5, 0.5, 0.5"/>
            <float name="specular_reflectance" value="$specular"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>

    <!-- low-poly torus, 10 x 6 quads -->
    <shape type="ply">
        <string name="filename" value="meshes/lowpoly_torus.ply"/>
        <transform name="to_world">
            <scale value="0.62"/>
            <rotate x="1" angle="-60"/>
            <rotate y="1" angle="20"/>
            <translate x="3.6"/>
        </transform>
        <bsdf type="phong">
            <rgb name="diffuse_reflectance" value="0.45, 0.3, 0.12"/>
            <float name="specular_reflectance" value="$specular"/>
            <float name="exponent" value="$exponent"/>
        </bsdf>
    </shape>
</scene>
