<scene version="3.0.0">
    <!-- The scenes' default environment: a uniform grey sky of radiance $ambient
         (each scene sets its own). The rasterizer reads it as the ambient term Ia. -->
    <emitter type="constant">
        <rgb name="radiance" value="$ambient"/>
    </emitter>
</scene>
