"""Pictures for people, not dataset formats: previews with boxes, the support-plane picture."""
