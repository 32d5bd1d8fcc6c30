"""Facts shared by every node: topic names and QoS (:mod:`.topics`), the message codec
(:mod:`.codec`) and parameter declarations with defaults (:mod:`.params`)."""
