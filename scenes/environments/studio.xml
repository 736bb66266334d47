<scene version="3.0.0">
    <!-- A photographer's studio: softboxes over a gradient (scenes/textures/studio.exr, resolved from the including scene's folder;
         written by textures/make_studio.py), scaled by $env_scale (default 1).
         Path tracing only: the rasterizer reads point, directional and constant emitters. -->
    <emitter type="envmap">
        <string name="filename" value="textures/studio.exr"/>
        <float name="scale" value="$env_scale"/>
    </emitter>
</scene>
