# How offroad-sim feeds rugd_net/model.onnx and reads its output (copy it beside the model file).
name: rugd_net
input:
  size: [128, 128]        # (height, width) the network was exported at [px]
  resize: bilinear
  color_order: rgb
  layout: nchw
  dtype: float32
  scale: 0.00392156862745098   # 1 / 255
  mean: [0.485, 0.456, 0.406]
  std: [0.229, 0.224, 0.225]
output:
  kind: logits
  layout: nchw
  name: logits
classes: rugd             # RUGD's 25 ids, mapped to YCOR by envs/class_maps/rugd.yaml
