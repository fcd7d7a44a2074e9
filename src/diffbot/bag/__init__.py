"""ROS 1 bags without ROS: the topic contract, reading bags into readings, writing them."""
from diffbot.bag.contract import BagError, Topics
from diffbot.bag.reader import BagData, read_bag
from diffbot.bag.writer import BagWriter

__all__ = ['BagData', 'BagError', 'BagWriter', 'Topics', 'read_bag']
