"""The multimodal representation (spec.md section 4): model, training, evaluation."""
