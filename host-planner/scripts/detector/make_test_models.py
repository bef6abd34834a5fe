"""Write the tiny ONNX test models in host-planner/tests/fixtures/ (a few KB each).

    python3 make_test_models.py

Both take `images` (1, 3, 320, 320) float32 like the real detector and return fixed tensors in
the two YOLO output layouts, with ultralytics-style `names` / `imgsz` metadata, so the Rust
tests can exercise ONNX Runtime, metadata parsing, both decoders and the letterbox mapping
without the trained model:

* `yolo-nms-layout.onnx`: (1, 300, 6) rows `x0 y0 x1 y1 score class`; rows 0 and 1 are boxes,
  the rest zeros.
* `yolo-raw-layout.onnx`: (1, 6, 2100) raw head `cx cy w h s_ugv s_quadruped`; anchors 7 and 8
  overlap (NMS keeps 7), anchor 100 is a quadruped, everything else scores 0.

The output also adds `0 * mean(images)`, so the input is really consumed.

* `yolo-nms-dynamic.onnx`: `images` (1, 3, height, width) of any size (a `dynamic=True` export,
  `imgsz` [320, 320], stride 32) and the (1, 300, 6) layout computed from the size it was given:
  row 0 a 40x20 ugv box centred in the input, row 1 a 20x20 quadruped box 10 px in from the
  input's bottom-right corner. The centred box lands on the frame's centre whatever the letterbox;
  the corner box lands inside the frame only when the input is the minimal rectangle.
"""

import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "fixtures")

NMS_ROWS = np.zeros((1, 300, 6), np.float32)
NMS_ROWS[0, 0] = [100.0, 120.0, 180.0, 200.0, 0.91, 0.0]
NMS_ROWS[0, 1] = [10.0, 80.0, 40.0, 130.0, 0.40, 1.0]

RAW = np.zeros((1, 6, 2100), np.float32)
RAW[0, :, 7] = [160.0, 160.0, 40.0, 20.0, 0.88, 0.10]
RAW[0, :, 8] = [162.0, 161.0, 40.0, 20.0, 0.70, 0.05]
RAW[0, :, 100] = [50.0, 100.0, 30.0, 30.0, 0.02, 0.60]


def make(name: str, value: np.ndarray) -> None:
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 320, 320])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(value.shape))
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["const", "z"], ["output0"]),
    ]
    inits = [numpy_helper.from_array(value, "const"), numpy_helper.from_array(np.array(0.0, np.float32), "zero")]
    graph = helper.make_graph(nodes, name, [images], [out], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="dreamtonav-tests")
    model.ir_version = 8
    for k, v in {"names": "{0: 'ugv', 1: 'quadruped'}", "imgsz": "[320, 320]", "task": "detect"}.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, os.path.join(OUT, name))


def make_dynamic(name: str) -> None:
    """Output = W * A + H * B + C with W, H the input's own width and height."""
    a, b, c = (np.zeros((1, 300, 6), np.float32) for _ in range(3))
    # row 0: (W/2 - 20, H/2 - 10, W/2 + 20, H/2 + 10), score 0.9, class 0
    a[0, 0, [0, 2]] = 0.5
    b[0, 0, [1, 3]] = 0.5
    c[0, 0] = [-20.0, -10.0, 20.0, 10.0, 0.9, 0.0]
    # row 1: (W - 30, H - 30, W - 10, H - 10), score 0.8, class 1
    a[0, 1, [0, 2]] = 1.0
    b[0, 1, [1, 3]] = 1.0
    c[0, 1] = [-30.0, -30.0, -10.0, -10.0, 0.8, 1.0]
    images = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, "height", "width"])
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 300, 6])
    nodes = [
        helper.make_node("Shape", ["images"], ["shape"]),
        helper.make_node("Cast", ["shape"], ["shape_f"], to=TensorProto.FLOAT),
        helper.make_node("Gather", ["shape_f", "i_h"], ["h"], axis=0),
        helper.make_node("Gather", ["shape_f", "i_w"], ["w"], axis=0),
        helper.make_node("Mul", ["w", "a"], ["wa"]),
        helper.make_node("Mul", ["h", "b"], ["hb"]),
        helper.make_node("Add", ["wa", "hb"], ["wahb"]),
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["c", "z"], ["cz"]),
        helper.make_node("Add", ["wahb", "cz"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(a, "a"),
        numpy_helper.from_array(b, "b"),
        numpy_helper.from_array(c, "c"),
        numpy_helper.from_array(np.array(2, np.int64), "i_h"),
        numpy_helper.from_array(np.array(3, np.int64), "i_w"),
        numpy_helper.from_array(np.array(0.0, np.float32), "zero"),
    ]
    graph = helper.make_graph(nodes, name, [images], [out], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="dreamtonav-tests")
    model.ir_version = 8
    meta = {"names": "{0: 'ugv', 1: 'quadruped'}", "imgsz": "[320, 320]", "stride": "32", "task": "detect"}
    for k, v in meta.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, os.path.join(OUT, name))


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    make("yolo-nms-layout.onnx", NMS_ROWS)
    make("yolo-raw-layout.onnx", RAW)
    make_dynamic("yolo-nms-dynamic.onnx")
    print("wrote", os.path.abspath(OUT))
