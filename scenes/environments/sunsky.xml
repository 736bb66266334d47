<scene version="3.0.0">
    <!-- Mitsuba's analytic sun and sky (the `sunsky` emitter, Mitsuba >= 3.9.1):
         the sun 40 degrees above the horizon, front left of the scenes' cameras,
         scaled by $env_scale (default 1: balances the default point light, key 40; at 0.1 the sky is
         ~0.01, black after the view transform next to the point-lit floor).
         Mitsuba's sky model is Z-up (its zenith is local +Z); these scenes are Y-up, so to_world turns
         local +Z to +Y. Without it the sky's horizon stood vertical: black above the scenes' horizon
         behind the objects and lit below the floor. sun_direction is in world space either way.
         Path tracing only: the rasterizer reads point, directional and constant emitters. -->
    <emitter type="sunsky">
        <transform name="to_world"><rotate x="1" angle="-90"/></transform>
        <vector name="sun_direction" x="-0.55" y="0.64" z="0.53"/>
        <float name="turbidity" value="3"/>
        <float name="sun_scale" value="$env_scale"/>
        <float name="sky_scale" value="$env_scale"/>
    </emitter>
</scene>
