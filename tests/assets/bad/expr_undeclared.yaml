certgen: 1
name: bad-sampled
kind: sampled-output-feedback
modes:
  - name: nl
    plant: {f: ["x2 + w1", "-x1 - 0.5*tanh(x2) + u1"], h: ["x1"]}
    observer: {f: ["z2 + 3*(y1 - z1)", "-z1 - 0.5*tanh(z2) + u1 + 2*(y1 - z1)"]}
    controller: {k: ["-z1 - z2"]}
