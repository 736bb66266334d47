<scene version="3.0.0">
    <!-- Mitsuba's analytic sun and sky (the `sunsky` emitter, Mitsuba >= 3.9.1):
         the sun 40 degrees above the horizon, front left of the scenes' cameras,
         scaled by $env_scale (default 1; the sun is very bright: try 0.05-0.2).
         Path tracing only: the rasterizer reads point, directional and constant emitters. -->
    <emitter type="sunsky">
        <vector name="sun_direction" x="-0.55" y="0.64" z="0.53"/>
        <float name="turbidity" value="3"/>
        <float name="sun_scale" value="$env_scale"/>
        <float name="sky_scale" value="$env_scale"/>
    </emitter>
</scene>
