"""The reduced-order plants (single leg, six legs) and the plant protocol they share."""
