predictor: {variant: adaln}
training: {? {a: 1} : 1}
