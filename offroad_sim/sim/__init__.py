"""MuJoCo side: model building, vehicle physics, cameras, rendering and ground-truth labels."""
