"""The Detector interface and the Grounded State Module: lifting, entity nodes, FIFO memory,
Retrieve, template resolution (paper section 3; supplement, GSM memory).
"""
